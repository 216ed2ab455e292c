# its dataset (sha256 17c5518ed55b...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 15000, validation success 0.898, 1 torch thread):
st2orl train --algo bc --dataset data/complex.h5 --out runs/seeds/bc_complex_s2 --seed 2 --updates 20000 --threads 1
# evaluated on test cases 0-499:
st2orl evaluate --policy bc --scenario complex --episodes 500 --json policy/checkpoints/bc_complex.eval.json
