# trained (RL episode 0, validation success 1.00):
st2orl train --algo sarl --scenario simple --out runs/sarl_simple --train-batches 25 --force
# evaluated on test cases 0-499:
st2orl evaluate --policy sarl --scenario simple --episodes 500 --lookahead query_env --json policy/checkpoints/sarl_simple.eval.json
st2orl evaluate --policy sarl --scenario simple --episodes 500 --lookahead cv --json policy/checkpoints/sarl_simple.cv.eval.json
