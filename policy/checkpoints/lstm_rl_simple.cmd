# trained (RL episode 10000, validation success 0.99):
st2orl train --algo lstm_rl --scenario simple --out runs/lstm_rl_simple --train-batches 25 --force
# evaluated on test cases 0-499:
st2orl evaluate --policy lstm_rl --scenario simple --episodes 500 --lookahead query_env --json policy/checkpoints/lstm_rl_simple.eval.json
st2orl evaluate --policy lstm_rl --scenario simple --episodes 500 --lookahead cv --json policy/checkpoints/lstm_rl_simple.cv.eval.json
