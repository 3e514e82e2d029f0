"""orient_opt.report"""
