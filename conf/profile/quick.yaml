# @package _global_
# Minutes on a laptop CPU: each command shrinks its own budgets here.
profile_name: quick
