;; Loops forever in the start section, before `_start`: fuel still stops it (`out-of-fuel`).
(module
  (memory (export "memory") 1)
  (func $boot (loop $l (br $l)))
  (start $boot)
  (func (export "_start"))
)
