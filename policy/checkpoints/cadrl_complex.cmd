# trained (RL episode 3000, validation success 0.90):
st2orl train --algo cadrl --scenario complex --out runs/cadrl_complex --force
# evaluated on test cases 0-499:
st2orl evaluate --policy cadrl --scenario complex --episodes 500 --lookahead query_env --json policy/checkpoints/cadrl_complex.eval.json
st2orl evaluate --policy cadrl --scenario complex --episodes 500 --lookahead cv --json policy/checkpoints/cadrl_complex.cv.eval.json
