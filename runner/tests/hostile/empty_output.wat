;; Exits 0 without writing anything (`invalid-output`).
(module
  (memory (export "memory") 1)
  (func (export "_start"))
)
