;; Exports `_start` taking a parameter (`missing-export`).
(module
  (memory (export "memory") 1)
  (func (export "_start") (param i32))
)
