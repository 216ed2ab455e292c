# trained (RL episode 0, validation success 0.97):
st2orl train --algo cadrl --scenario simple --out runs/cadrl_simple --force
# evaluated on test cases 0-499:
st2orl evaluate --policy cadrl --scenario simple --episodes 500 --lookahead query_env --json policy/checkpoints/cadrl_simple.eval.json
st2orl evaluate --policy cadrl --scenario simple --episodes 500 --lookahead cv --json policy/checkpoints/cadrl_simple.cv.eval.json
