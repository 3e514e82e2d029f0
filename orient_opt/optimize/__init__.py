"""orient_opt.optimize"""
