"""orient_opt.io"""
