"""Training: one `Run` (folder, resume, log, validation, autosave, signals) and the three trainers
that use it: `offline` (ST2-ORL, IQL, BC on a dataset), `value_rl` (CADRL, LSTM-RL, SARL) and `ppo`
(DS-RNN). The update maths lives in `policy.algos`."""
