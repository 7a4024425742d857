# @package _global_
# The paper's settings (the default profile).
profile_name: default
