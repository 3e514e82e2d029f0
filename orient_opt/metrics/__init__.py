"""orient_opt.metrics"""
