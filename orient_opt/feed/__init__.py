"""orient_opt.feed"""
