"""hftpc"""
