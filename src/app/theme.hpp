// The app's look: a dark neutral Fusion theme. Colours in a photo are judged against grey, not
// against the desktop's accent colours, and the chrome should not outshine the image.
#pragma once

class QApplication;

namespace pelt::app {

void useDarkTheme(QApplication& app);

}  // namespace pelt::app
