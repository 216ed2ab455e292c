# its dataset (sha256 6d6c40551c70...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 17500, validation success 0.928, 1 torch thread):
st2orl train --algo st2orl --dataset data/complex.h5 --out runs/seeds/st2orl_complex_s1 --seed 1 --updates 20000 --threads 1
# (the run was started with a smaller --updates and continued with this command plus --resume; a resumed run equals an uninterrupted one)
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario complex --episodes 500 --json policy/checkpoints/st2orl_complex.eval.json
