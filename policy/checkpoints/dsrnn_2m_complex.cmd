# trained (1350240 env steps, validation success 0.87): the 1 M run continued to 2 M steps
st2orl train --algo dsrnn --scenario complex --out runs/dsrnn_complex --force
st2orl train --algo dsrnn --scenario complex --out runs/dsrnn_complex --resume --env-steps 2000000
# evaluated on test cases 0-499:
st2orl evaluate --policy policy/checkpoints/dsrnn_2m_complex.pt --episodes 500 --json policy/checkpoints/dsrnn_2m_complex.eval.json
