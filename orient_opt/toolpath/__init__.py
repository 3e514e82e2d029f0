"""orient_opt.toolpath"""
