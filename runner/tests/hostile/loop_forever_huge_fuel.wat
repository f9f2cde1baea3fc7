;; Loops forever; run with a huge fuel budget and a short deadline (`deadline-exceeded`).
(module
  (memory (export "memory") 1)
  (global $g (mut i64) (i64.const 0))
  (func (export "_start")
    (loop $l (global.set $g (i64.add (global.get $g) (i64.const 1))) (br $l)))
)
