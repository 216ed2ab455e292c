# trained (1000320 env steps, validation success 0.56):
st2orl train --algo dsrnn --scenario complex --out runs/dsrnn_complex --force
# evaluated on test cases 0-499:
st2orl evaluate --policy dsrnn --scenario complex --episodes 500 --json policy/checkpoints/dsrnn_complex.eval.json
