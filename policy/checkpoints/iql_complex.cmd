# its dataset (sha256 17c5518ed55b...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 20000, validation success 0.522, 1 torch thread):
st2orl train --algo iql --dataset data/complex.h5 --out runs/seeds/iql_complex_s0 --seed 0 --updates 20000 --threads 1
# evaluated on test cases 0-499:
st2orl evaluate --policy iql --scenario complex --episodes 500 --json policy/checkpoints/iql_complex.eval.json
