# trained (update 15000, validation success 0.91):
.venv/bin/st2orl train --eval-every 5000 --algo bc --dataset data/complex.h5 --out runs/bc_complex --updates 15000
# evaluated on test cases 0-499:
st2orl evaluate --policy bc --scenario complex --episodes 500 --json policy/checkpoints/bc_complex.eval.json
