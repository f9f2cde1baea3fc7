;; Loops forever: stopped by fuel (`out-of-fuel`).
(module
  (memory (export "memory") 1)
  (func (export "_start") (loop $l (br $l)))
)
