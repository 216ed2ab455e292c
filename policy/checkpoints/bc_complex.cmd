# its dataset (sha256 6d6c40551c70...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 15000, validation success 0.902, 1 torch thread):
st2orl train --algo bc --dataset data/complex.h5 --out runs/seeds/bc_complex_s0 --seed 0 --updates 20000 --threads 1
# evaluated on test cases 0-499:
st2orl evaluate --policy bc --scenario complex --episodes 500 --json policy/checkpoints/bc_complex.eval.json
