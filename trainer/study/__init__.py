"""The paper's human query study (Sec. ex_humanQuery, Fig. ex4): a grid of fixed-command policies, pairs of them
chosen to spread d_disc evenly, their answers, and the logistic fit that reads the discriminability threshold off
the "can't decide" answers. Headless with scripted answers (``study``), or on the platform with people's
(``settings`` for the experiment, ``stored`` for its report, ``threshold`` for an experiment that uses its fit)."""
