# trained (update 15000, validation success 0.94):
.venv/bin/st2orl train --algo bc --dataset data/simple.h5 --out runs/bc_simple --updates 20000 --eval-every 5000
# evaluated on test cases 0-499:
st2orl evaluate --policy bc --scenario simple --episodes 500 --json /work/main/policy/checkpoints/bc_simple.eval.json
