<?xml version="1.0"?>
<opencv_storage>
<M1 type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    450.0 0.0 159.5 0.0
    450.0 127.5 0.0 0.0
    1.0</data></M1>
<D1 type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.05 0.0 0.0002 -0.0001
    0.0</data></D1>
<S type_id="opencv-matrix">
  <rows>2</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    320.0 256.0</data></S>
<M4 type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    337.5 0.0 127.5 0.0
    337.5 95.5 0.0 0.0
    1.0</data></M4>
<D4 type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    0.0 0.0 0.0 0.0
    0.0</data></D4>
<S4 type_id="opencv-matrix">
  <rows>2</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    256.0 192.0</data></S4>
<Rlp type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    0.973417168333576 -0.0 0.2290393337255473 0.0
    1.0000000000000002 0.0 -0.2290393337255473 0.0
    0.973417168333576</data></Rlp>
<Tlp type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    -175.2150903000437 -0.0 41.22708007059851</data></Tlp>
</opencv_storage>
