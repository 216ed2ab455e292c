# trained (RL episode 1000, validation success 0.98):
st2orl train --algo sarl --scenario complex --out runs/sarl_complex --train-batches 25 --force
# evaluated on test cases 0-499:
st2orl evaluate --policy sarl --scenario complex --episodes 500 --lookahead query_env --json policy/checkpoints/sarl_complex.eval.json
st2orl evaluate --policy sarl --scenario complex --episodes 500 --lookahead cv --json policy/checkpoints/sarl_complex.cv.eval.json
