;; Grows memory one page at a time, ignoring the result, until refused (`memory-limit`).
(module
  (memory (export "memory") 1)
  (func (export "_start") (loop $l (drop (memory.grow (i32.const 1))) (br $l)))
)
