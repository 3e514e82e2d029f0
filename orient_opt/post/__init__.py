"""orient_opt.post"""
