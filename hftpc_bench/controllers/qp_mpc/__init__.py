"""qp_mpc"""
