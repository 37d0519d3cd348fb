"""MaterialX documents (`.mtlx`) composed into USD stages, as OpenUSD's usdMtlx file-format
plugin would compose them (usd-core's wheels ship no usdMtlx plugin).

- compose.py: the composition hook: before a stage opens, every `.mtlx` its layers
  reference, payload or sublayer is translated and registered under the identifier
  composition will look up (docs/materials.md, "Reading .mtlx files")
- document.py: reading a document and its xi:includes (asset roots checked, warnings)
- reader.py: a document as a USD layer, usdMtlx's layout; nodegraph.py: node graphs;
  looks.py: looks, collections, material variants; ports.py: inputs and outputs;
  values.py: MaterialX types and values as USD ones
- library.py: the standard library and the nodedef a node instantiates (usdMtlx's match)
- dependencies.py: the files a document makes a render read (the farm's submission check)
"""
