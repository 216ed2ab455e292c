"""Update maths and each method's own buffer, one file each: `bc`, `iql` (ST2-ORL and the IQL baseline),
`value_rl` (CADRL, LSTM-RL, SARL), `ppo` (DS-RNN); `online` holds what the two online configs share.
The loops that run them are in `policy.training`."""
