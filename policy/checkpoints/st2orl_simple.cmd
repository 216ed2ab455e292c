# trained (update 15000, validation success 0.98):
.venv/bin/st2orl train --algo st2orl --dataset data/simple.h5 --out runs/st2orl_simple --updates 30000 --eval-every 5000
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario simple --episodes 500 --json policy/checkpoints/st2orl_simple.eval.json
# stopped by hand at update 25,400 once validation had flattened (0.96, 0.94 at 20k, 25k)
