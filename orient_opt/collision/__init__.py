"""orient_opt.collision"""
