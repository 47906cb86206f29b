"""Exchange formats: COCO detection JSON, YOLO txt, Pascal VOC XML, Label Studio pre-annotations."""
