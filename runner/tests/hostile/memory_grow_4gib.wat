;; Grows memory towards 4 GiB: refused past the limit and reported (`memory-limit`), not -1.
(module
  (memory (export "memory") 1)
  (func (export "_start") (drop (memory.grow (i32.const 65535))))
)
