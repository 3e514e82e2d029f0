"""orient_opt.nurbs"""
