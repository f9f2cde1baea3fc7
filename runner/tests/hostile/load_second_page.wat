;; Loads from its second page, which it never grew into (`trap`, out of bounds), even when the
;; slot it runs in held a bigger memory a run ago (see `grow_and_write`).
(module
  (memory (export "memory") 1)
  (func (export "_start") (drop (i32.load (i32.const 65544))))
)
