"""Detection metrics (SPEC section 3) and COCO evaluation."""
