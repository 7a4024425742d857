# @package _global_
# Seconds: the in-process tests.
profile_name: tiny
