# trained (update 25000, validation success 0.57):
.venv/bin/st2orl train --dataset data/complex.h5 --eval-every 5000 --algo iql --frames 1 --out runs/iql_complex --updates 30000 --resume
# evaluated on test cases 0-499:
st2orl evaluate --policy iql --scenario complex --episodes 500 --json policy/checkpoints/iql_complex.eval.json
