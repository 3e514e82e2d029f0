"""orient_opt.tools"""
