# trained (update 25000, validation success 0.82):
.venv/bin/st2orl train --algo iql --dataset data/simple.h5 --out runs/iql_simple_b100 --updates 30000 --eval-every 5000 --frames 1
# evaluated on test cases 0-499:
st2orl evaluate --policy iql --scenario simple --episodes 500 --json policy/checkpoints/iql_simple.eval.json
