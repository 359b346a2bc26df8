"""views/figures"""
