# its dataset (sha256 6d6c40551c70...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 17500, validation success 0.510, 1 torch thread):
st2orl train --algo iql --dataset data/complex.h5 --out runs/seeds/iql_complex_s2 --seed 2 --updates 20000 --threads 1
# evaluated on test cases 0-499:
st2orl evaluate --policy iql --scenario complex --episodes 500 --json policy/checkpoints/iql_complex.eval.json
