# executor dask needs a scheduler address
name: bad
scenario: paper
runs: 3
executor: dask
