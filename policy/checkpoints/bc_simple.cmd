# its dataset (sha256 a5218d03c8a9...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --out data/simple.h5
# trained (update 15000, validation success 0.966, 1 torch thread):
st2orl train --algo bc --dataset data/simple.h5 --out runs/seeds/bc_simple_s0 --seed 0 --updates 20000 --threads 1
# evaluated on test cases 0-499:
st2orl evaluate --policy bc --scenario simple --episodes 500 --json policy/checkpoints/bc_simple.eval.json
