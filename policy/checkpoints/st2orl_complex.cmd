# its dataset (sha256 17c5518ed55b...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 25000, validation success 0.948, 1 torch thread):
st2orl train --algo st2orl --dataset data/complex.h5 --out runs/long30k/st2orl_tau07_complex_s0 --seed 0 --updates 30000 --threads 1 --tau 0.7
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario complex --episodes 500 --json policy/checkpoints/st2orl_complex.eval.json
