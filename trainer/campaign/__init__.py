"""`dapper campaign`: the paper's experiments as one data file, run where they are missing or unfinished (a
local pool or Ray), followed by a status table and reported from the runs' logs.

``spec`` reads and expands the file, ``version`` names the code that makes a run, ``state`` reads a run folder's
state, ``engine`` runs what is left, ``status`` and ``report`` read the logs; only ``engine`` loads the training
stack, so that status and report over committed logs need neither torch nor MuJoCo.
"""
