"""orient_opt.kinematics"""
