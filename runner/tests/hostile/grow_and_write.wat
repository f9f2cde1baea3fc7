;; Grows its memory from 1 to 2 pages and writes a marker in the new page, then ends without a
;; plan (`invalid-output`). Starts with `unreachable` (a `trap`) if its memory is not exactly
;; its initial page: a reused slot must look new. Used with `load_second_page` on a one-slot
;; pool: the slot keeps the grown page mapped, and only the bounds checks stand between it
;; and the next instance.
(module
  (memory (export "memory") 1)
  (func (export "_start")
    (if (i32.ne (memory.size) (i32.const 1)) (then unreachable))
    (drop (memory.grow (i32.const 1)))
    (i32.store (i32.const 65544) (i32.const 0x5ec2e7)))
)
