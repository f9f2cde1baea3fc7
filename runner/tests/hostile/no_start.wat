;; Exports no `_start` (`missing-export`).
(module
  (memory (export "memory") 1)
  (func (export "main"))
)
