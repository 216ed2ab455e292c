# trained (RL episode 10000, validation success 0.98):
st2orl train --algo lstm_rl --scenario complex --out runs/lstm_rl_complex --train-batches 25 --force
# evaluated on test cases 0-499:
st2orl evaluate --policy lstm_rl --scenario complex --episodes 500 --lookahead query_env --json policy/checkpoints/lstm_rl_complex.eval.json
st2orl evaluate --policy lstm_rl --scenario complex --episodes 500 --lookahead cv --json policy/checkpoints/lstm_rl_complex.cv.eval.json
