"""The paper's human query study (Sec. ex_humanQuery, Fig. ex4) as a scripted experiment: a grid of fixed-command
policies, pairs of them chosen to spread d_disc evenly, their answers, and the logistic fit that reads the
discriminability threshold off the "can't decide" answers."""
